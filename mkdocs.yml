site_name: trajopt
docs_dir: docs
nav:
  - Home: index.md
  - Architecture: architecture.md
  - Scene format: scene-format.md
  - Collision: collision.md
  - Certificate: certificate.md
  - Scenes: scenes.md
  - Planners: planners.md
  - Formation: formation.md
  - Command line: cli.md
  - Benchmarks: benchmarks.md
