site_name: tddp
site_description: Stochastic DDP with temporally decomposed, learned dynamics
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Architecture: architecture.md
  - Tutorials:
      - 1. A task in YAML: tutorials/1-yaml-task.md
      - 2. The same task in Python: tutorials/2-python-task.md
      - 3. A model plugin package: tutorials/3-model-plugin.md
      - 4. A planner plugin in an experiment: tutorials/4-planner-plugin.md
      - 5. Skills and a bifurcation: tutorials/5-skill-graph.md
  - Guides:
      - Task files: task-files.md
      - Writing a plugin: writing-a-plugin.md
      - Planning: planning.md
      - LWR: lwr.md
      - Neural-network models: nn.md
      - The episode database: database.md
      - Experiments: experiments.md
      - Learning: learning.md
      - Gymnasium and a model-free baseline: gymnasium.md
  - Results: results.md
  - Reference:
      - Task-file reference: reference/task-file.md
      - Command line: cli.md
      - Python API: reference/api.md
  - Performance: performance.md

exclude_docs: |
  scripts/

hooks:
  - docs/scripts/gen_pages.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/scripts/griffe_rst.py:RestToMarkdown
            docstring_style: google
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            show_if_no_docstring: false
            heading_level: 2
