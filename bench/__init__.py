"""Benchmarks: ratios against a reference or a peer, measured in one process on the same data."""
