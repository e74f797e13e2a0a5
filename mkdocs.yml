# The documentation site: `mkdocs serve` to read it locally, `mkdocs build --strict` (in .ci/run)
# to build it into site/; a broken link, anchor or snippet, or a page left out of the nav, fails
# the strict build. Needs the docs extra (pip install -e ".[docs]"; dev includes it).
site_name: kinid
site_description: Identify kinematic models (joint axes, positions, tracker offsets) from motion data.
docs_dir: docs
strict: true

theme:
  name: material
  font: false  # no Google Fonts: the site reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

nav:
  - Home: index.md
  - User guide:
      - Identifying a model: guide/identify.md
      - Recordings: guide/recordings.md
      - Skin markers: guide/markers.md
      - Robot calibration: guide/calibration.md
      - Moving robots, clock offsets: guide/time-offsets.md
      - Grids (kinid compare): guide/grids.md
      - Models, use and export: guide/models.md
      - xacro models (ROS descriptions): guide/xacro.md
      - Seeing a run (report.html, kinid view): guide/view.md
      - pytorch-kinematics: guide/pytorch-kinematics.md
      - Command line: guide/cli.md
  - Plugin author's guide:
      - Writing plugins: plugins/index.md
      - Joint types: plugins/joint-types.md
      - Encoders: plugins/encoders.md
      - Regularizers: plugins/regularizers.md
      - Recording and model formats: plugins/recording-formats.md
      - API reference: api.md
  - Method: method.md
  - Results: results.md
  - Reliability: reliability.md
  - Tests and benchmarks: tests.md
  - Where things live: layout.md
  - Example models: example-models.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets:
      # docs/index.md takes its text from README.md's marked sections (one source)
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              # a parameter left unannotated (to avoid an import cycle) is not a docs error
              warn_missing_types: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
