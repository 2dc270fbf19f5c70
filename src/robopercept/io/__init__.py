"""Readers and writers of standard formats, and dataset loaders (``io.datasets``)."""
