# A randomised look tried on the Cycles val part and not kept (docs/experiments.md, section 8, "What the first
# randomisation misread, and three more randomisations"): the broad highlights of looks-broad-highlights.yaml,
# and the light's ranges moved to cover what `scripts/renderer_looks_probe.py fit` measured of Cycles' light on
# its val renders before the fit had a reflection term (ambient about 0.5, sun 0.83, sky 0.43 on the objects'
# pixels of the denoised renders; the first randomisation's ranges, configs/looks-v1.yaml, put Cycles at their
# low edge): sun 0.7 to 1.3, ambient 0.3 to 1.2, sky 0.2 to 0.7. Data and training as in looks-broad-highlights.yaml, with data/looks-fitted-light.
render:
  appearance:
    sun: [0.7, 1.3]
    sun_tint: 0.1
    ambient: [0.3, 1.2]
    sky: [0.2, 0.7]
    bounce: [0.0, 0.3]
    shadow_blur: [1.0, 4.0]
    specular: [0.0, 1.5]
    shininess: [0.15, 2.0]
    exposure: [0.8, 1.3]
    gamma: [0.85, 1.15]
    albedo: 0.1
    pixel_noise: [0.0, 12.0]
