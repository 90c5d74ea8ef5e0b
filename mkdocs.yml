# The docs site (docs/): `bash scripts/docs.sh` builds it with --strict into site/, offline:
# no CDN, no web fonts (font: false), no analytics, no social cards.
site_name: evo0-eval
site_description: Rigorous, repeatable evaluation of robot VLA policies
docs_dir: docs
site_dir: site
use_directory_urls: false
strict: true
theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
extra:
  generator: false
plugins:
  - search
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - attr_list
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Operator guide:
      - Operator guide: operator.md
      - Checks before a session: checks.md
      - Safety limits: safety.md
      - Server identity and metrics: identity-and-metrics.md
      - Blind review: review.md
  - Protocols:
      - Protocols: protocols.md
      - Protocol schema: protocol-schema.md
  - Reports: reports.md
  - Statistics:
      - Overview: statistics.md
      - Rates and differences: stats-binary.md
      - Paired designs: stats-paired.md
      - Pooled tests and Holm: stats-pooled.md
      - Ring scores: stats-rings.md
      - Quick statistics: stats-quick.md
      - Stopping early: stopping.md
      - Stopping validity: stopping-validity.md
      - Repeated intervals: repeated-ci.md
      - Choosing a design: designs.md
      - Sequential tests for ring scores: ordinal-sequential.md
      - Robustness as degradation: degradation.md
      - Degradation test size: degradation-validity.md
      - Three or more policies: multi-policy.md
      - Sim-assisted estimates: ppi.md
  - Sim: sim.md
  - Data: data.md
  - Episodes and datasets: episodes.md
  - Deployment:
      - Deployment: deployment.md
      - Threat model: threat-model.md
  - Command reference: cli.md
  - Performance: performance.md
  - Contributing:
      - Contributing: contributing.md
      - Typing: typing.md
      - Design notes: design-notes.md
