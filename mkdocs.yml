site_name: studio
site_description: Semi-active MR-damper control of base-isolated structures, centred on CasADi
theme:
  name: material
hooks:
  - docs/hooks/tutorials.py
exclude_docs: |
  hooks/
markdown_extensions:
  - attr_list
  - md_in_html
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
nav:
  - Home: index.md
  - Tutorials:
      - Model the testbed and shake it: tutorials/10-model-and-shake.md
      - Identify a damper: tutorials/20-identify-damper.md
      - Design an LPV controller: tutorials/30-design-lpv.md
      - Design the LPV H2 controller: tutorials/35-design-lpv-h2.md
      - Compare controllers on earthquakes: tutorials/40-compare-controllers.md
      - A study over many earthquakes: tutorials/50-study.md
      - "Deploy: generate C for the 500 Hz loop": tutorials/60-deploy-c.md
      - NMPC beside LPV: tutorials/70-nmpc-beside-lpv.md
      - Bring your own structure: tutorials/80-bring-your-own-structure.md
  - Reference:
      - Architecture: architecture.md
      - The report: report.md
      - Problem files: problems.md
      - Metrics and benchmark indices: metrics.md
      - "Second testbed: Dyke et al. (1996)": dyke1996.md
      - API: api.md
      - Models: models.md
      - Simulator: simulator.md
      - Time scale and passive baseline: baselines.md
      - Clipped-optimal control: clipped-optimal.md
      - LMI synthesis: synthesis.md
      - LPV controller at 500 Hz: lpv-runtime.md
      - "The LPV H2 design: force coordinates": lpv-h2.md
      - Generated C on a microcontroller: embedded.md
      - Robustness: robustness.md
      - "How good can it get? The bound": bound.md
      - Studies on a Dask cluster: dask-cluster.md
      - "Nothing silently wrong: errors, faults, interrupts": reliability.md
      - Design by closed-loop optimisation: tuning.md
      - What each controller reads: controllers-read.md
