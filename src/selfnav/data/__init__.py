"""Data: scans as the paper's tiny images, decision records as Parquet shards, and the
training sets the CNN learns from."""
