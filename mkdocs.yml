# The documentation site. Build: `mkdocs build --strict --site-dir <dir>` (warnings are errors;
# needs no network). Dependencies: the `docs` extra. The API pages (docs/api/) are generated
# from the docstrings by mkdocstrings (griffe reads the sources statically: nothing is imported).
site_name: crl_sb3
site_description: >-
  Causal reinforcement learning for robot-led reminiscence therapy: a Gymnasium environment,
  a causal pipeline and CRL agents on Stable-Baselines3.
docs_dir: docs
site_dir: site
use_directory_urls: true

theme:
  name: material
  font: false          # no Google Fonts: the site works offline
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - navigation.indexes
    - toc.follow
    - search.highlight
    - content.code.copy
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      primary: teal
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      primary: teal
      toggle:
        icon: material/brightness-4
        name: Light mode

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
      toc_depth: 3
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            docstring_section_style: table
            heading_level: 2
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            summary:
              classes: true
              functions: true
              attributes: false
              modules: false
            scoped_crossrefs: true
            show_if_no_docstring: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - The environment card: env.md
      - The causal pipeline: causal.md
      - The causal world model: world-model.md
      - "SB3 and the CRL agents": sb3.md
      - CRL on your own environment: your-env.md
      - "On-policy algorithms: MaskablePPO": maskable-ppo.md
      - The RL Zoo: zoo.md
      - The reproduction report: reproduction.md
      - Statistics and their coverage: statistics.md
      - Ablations: ablations.md
      - Deployment as a dialogue agent: deploy.md
      - Performance: performance.md
      - What each command writes: outputs.md
      - Architecture: architecture.md
  - API reference:
      - api/index.md
      - crl_sb3.mdp: api/mdp.md
      - crl_sb3.envs: api/envs.md
      - crl_sb3.calibration: api/calibration.md
      - crl_sb3.causal: api/causal.md
      - crl_sb3.world_model: api/world_model.md
      - crl_sb3.priors: api/priors.md
      - crl_sb3.common: api/common.md
      - crl_sb3.qlearning: api/qlearning.md
      - crl_sb3.dqn: api/dqn.md
      - crl_sb3.dyna: api/dyna.md
      - crl_sb3.engine: api/engine.md
      - crl_sb3.reproduce: api/reproduce.md
      - crl_sb3.deploy: api/deploy.md
      - crl_sb3.harness and crl_sb3.cli: api/harness.md
      - Utilities: api/utilities.md
