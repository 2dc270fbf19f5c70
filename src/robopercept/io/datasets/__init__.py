"""Dataset loaders returning robopercept's core types."""
