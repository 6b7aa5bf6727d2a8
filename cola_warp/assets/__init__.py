"""G1 description, carried objects and the MjSpec scene builder."""
