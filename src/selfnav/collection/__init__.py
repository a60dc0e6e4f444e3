"""Data collection: the paper's self-supervised random walk and the privileged expert.

Both write :mod:`selfnav.data.records` shards; :mod:`selfnav.collection.job` splits a
job into seeded chunks so the records never depend on how many workers ran it.
"""
