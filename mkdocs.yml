site_name: drivetrain
site_description: Designing and analysing power transmissions, from dual-clutch gearboxes to magnetic gears
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Architecture: architecture.md
  - Variants: variants.md
  - Data formats: data-formats.md
  - Extending: extending.md
  - Network components: components.md
  - Magnetic-gear FEM: magnetics-fem.md
  - Saturating analytical model: magnetics-saturation.md
  - Short gears in 3D (end effects): magnetics-fem3d.md
  - Manufacturing tolerances: tolerance.md
  - API:
      - Config, runner, results: api/config-runner-results.md
      - Uncertainty (ch. 2): api/uncertainty.md
      - Mechanics: api/mechanics.md
      - Planetary (ch. 4): api/planetary.md
      - DCT (ch. 3): api/dct.md
      - NVH (ch. 3.4-3.6): api/nvh.md
      - Magnetics (ch. 5-7.6): api/magnetics.md
      - Optimisation (ch. 5.2): api/optimize.md
      - Tolerances (ch. 2 on ch. 5-6): api/tolerance.md
      - Magnetic gearbox (ch. 5.3, 7): api/mgbox.md
      - Test rig (ch. 8): api/testrig.md
