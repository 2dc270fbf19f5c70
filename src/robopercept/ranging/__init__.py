"""Range from a single omnidirectional image: per-column features and GP range models."""
