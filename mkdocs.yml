site_name: refstate_dfm
site_description: Consistent reference-state initialization of fractured poromechanics models
docs_dir: docs
nav:
  - Home: index.md
  - Geometry and scene files: geometry_and_scenes.md
  - Network cleaning: cleaning.md
  - Grids: grids.md
  - Flow discretization: flow_discretization.md
  - Fracture flow: fracture_flow.md
  - Mechanics discretization: mechanics_discretization.md
  - Contact mechanics: contact_mechanics.md
  - The model: model.md
  - Initialization: initialization.md
