"""Result bundles (JSON, CSV, manifest), figures and terminal tables, written from result data."""
