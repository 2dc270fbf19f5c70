"""End-to-end pipelines composed from the stages; the CLI is a thin wrapper over these."""
