"""Infrastructure: errors, atomic files, JSON reading, the input and output policy, signals."""
