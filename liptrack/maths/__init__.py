"""Shared maths, pure numpy: rotations (:mod:`.rotations`) and polygons (:mod:`.geometry`)."""
