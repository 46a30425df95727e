# The documentation site: `mkdocs build --strict` (tests/test_docs.py runs it), `mkdocs serve` to read it.
site_name: jaxpursuit
site_description: A JAX pursuit-evasion simulator with obstacles and a fused SAC trainer, reproducing progressive RL
docs_dir: docs
theme:
  name: mkdocs
nav:
  - Overview: index.md
  - Training and config: training.md
  - Curriculum: curriculum.md
  - Protocols: protocol.md
  - Evaluation and pictures: evaluation.md
  - Results: results.md
  - Environment and choices: environment.md
  - Reliability: reliability.md
  - Benchmarks: benchmarks.md
  - Interop: interop.md
  - Notebooks: notebooks.md
  - Architecture: architecture.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
