# A small office floor, 10 x 24 m at 0.1 m, shipped for `selfnav evaluate --suite`.
image: floor.pgm
resolution: 0.1
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
start_zones: [[5.0, 2.0, 0.75]]
goal: [5.0, 22.0, 0.5]
