"""DCT model (thesis ch. 3): layout, bearing forces, synchronisers."""
