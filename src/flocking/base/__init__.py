"""The base floor: what every other floor may use (errors, atomic files, output folders, the
clock), importing nothing of the project above it."""
