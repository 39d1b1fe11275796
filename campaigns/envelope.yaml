# Success envelope of both controller setups over speed x S-curve radius, on dry and on
# slippery ground (docs/campaigns.md). Run:
#   bike campaign run campaigns/envelope.yaml --out runs/envelope --local-workers 2
name: envelope
description: >-
  Both setups on S-curves (15 m straight, left then right 90 degree arcs of the radius,
  10 m straight) at 8-24 km/h; friction check at mu 0.9 (dry asphalt) and 0.6 (wet);
  two noise seeds per cell.
configs: [paper, improved]
# the point mass with its friction check, and the Whipple bicycle with its tyres
plant: [pointmass, whipple]
tracks:
  - s_curve: {radius_m: [4, 5, 6, 7, 8, 10, 12], straight_m: 15, exit_m: 10}
speeds_kmh: [8, 10, 12, 14, 16, 18, 20, 22, 24]
seeds: 2
perturb:
  mu: [0.6, 0.9]
