"""Datasets: shard schema, writer, reader, build, import/export, windows."""
