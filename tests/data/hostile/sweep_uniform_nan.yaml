# a random parameter drawn from uniform [1, nan]
base: paper_3r.yaml
overrides: {simulation: {duration: 0.05}}
variants: {a: {}}
samples: 2
parameters:
  noise:
    uniform: [1, .nan]
    set: sensing.pixel_noise
