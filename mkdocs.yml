site_name: tireforce
site_description: Real-time tire force estimation on the CAN bus
docs_dir: docs
site_dir: build/site
strict: true
use_directory_urls: false
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
hooks:
  - docs_hooks/mathml.py
extra_css:
  - stylesheets/mathml.css
nav:
  - Home: index.md
  - Tutorials:
      - The demo explained: tutorials/demo.md
      - Replaying your first log: tutorials/first-replay.md
      - Bringing up a new car: tutorials/new-car.md
      - The daemon on vcan0 and can0: tutorials/daemon.md
  - How-to guides:
      - CAN FD: how-to/can-fd.md
      - Several buses: how-to/several-buses.md
      - Friction brakes: how-to/friction-brakes.md
      - Online mass: how-to/online-mass.md
      - Calibrate the stds: how-to/calibrate-stds.md
      - The SocketCAN tier: how-to/socketcan-tier.md
      - Fleet replay: how-to/fleet.md
  - Reference:
      - Command line: reference/cli.md
      - Configuration keys: reference/config.md
      - Signal profile: reference/profile.md
      - CSV columns: reference/csv.md
      - Estimate frames: reference/frames.md
      - Bits and modes: reference/bits.md
      - Exit codes: reference/exit-codes.md
  - Explanation:
      - The paper's method: explanation/method.md
      - The estimator: explanation/estimator.md
      - Drive layouts: explanation/drive_layouts.md
      - The CAN layer: explanation/can.md
      - Configuration files: explanation/configuration.md
      - Replay: explanation/replay.md
      - The live daemon: explanation/daemon.md
      - The simulator: explanation/simulator.md
      - Real cars: explanation/cars.md
      - Validation: explanation/validation.md
      - Validation results: explanation/validation-results/report.md
      - Performance: explanation/performance.md
      - Reliability: explanation/reliability.md
      - Tests: explanation/tests.md
      - Development: explanation/development.md
