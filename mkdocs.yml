site_name: hybridnav
site_description: Indoor mobile-robot navigation to a target object with a 2D LiDAR and a camera
docs_dir: docs
site_dir: site
repo_url: ""
theme:
  name: material
  features: [navigation.sections, content.code.copy]
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            show_source: false
            show_root_heading: true
            members_order: source
            docstring_style: sphinx
            show_if_no_docstring: false
            filters: ["!^_"]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Simulator: simulator.md
  - Classical navigation: classical.md
  - Learning: learning.md
  - Perception: perception.md
  - Mapping (SLAM): mapping.md
  - Robots: robots.md
  - ROS: ros.md
  - Ray: cluster.md
  - BARN benchmark: barn.md
  - Results: results.md
  - Architecture: architecture.md
  - API reference:
      - Run specs and evaluation: api/eval.md
      - Training: api/learning.md
      - Navigators: api/navigation.md
      - Planning: api/planning.md
      - Mapping (SLAM): api/slam.md
      - Exploration: api/explore.md
      - Experiments: api/experiments.md
      - Speed benchmarks: api/bench.md
      - Simulator and envs: api/sim.md
      - Robots, maps, conditions: api/world.md
      - ROS: api/ros.md
      - Command line: api/cli.md
exclude_docs: |
  hooks.py
