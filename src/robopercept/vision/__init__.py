"""Classical image processing: colour filtering, background models, blobs."""
