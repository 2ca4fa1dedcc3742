"""The library of candidate effects a joint model may be missing."""
