base: paper_3r.yaml
variants: {a: {}}
