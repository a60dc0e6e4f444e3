"""Data: scans as the paper's tiny images, decision records as Parquet shards (read through
:func:`selfnav.data.dataset.open_dataset`, which verifies them), and the training sets
the CNN learns from."""
