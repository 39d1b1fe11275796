# Monte Carlo over the bike and the loop (docs/campaigns.md). Run:
#   bike campaign run campaigns/perturb.yaml --out runs/perturb --local-workers 2
name: perturb
description: >-
  Both setups on a 7 m S-curve at 12, 16 and 20 km/h; 20 draws of a perturbed bike
  (CoG height, trail, mass) and loop (noise, computation/actuation delay) on mu 0.8.
configs: [paper, improved]
plant: pointmass
tracks:
  - s_curve: {radius_m: 7, straight_m: 15, exit_m: 10}
speeds_kmh: [12, 16, 20]
seeds: 1
seed: 18
samples: 20
perturb:
  mass_scale: {uniform: [0.8, 1.2]}
  com_height_scale: {normal: [1.0, 0.1]}
  trail_scale: {uniform: [0.5, 1.5]}
  noise_scale: {uniform: [0.5, 2.0]}
  delay_ms: {uniform: [0, 40]}
  mu: 0.8
