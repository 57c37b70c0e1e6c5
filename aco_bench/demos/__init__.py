"""Expert demonstrations: one HDF5 file per episode, an index, and a torch Dataset over them."""
