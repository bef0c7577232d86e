site_name: refstate_dfm
site_description: Consistent reference-state initialization of fractured poromechanics models
docs_dir: docs
theme:
  name: mkdocs
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Theory (paper equations to code): theory.md
  - Verification: verification.md
  - Geometry and scene files: geometry_and_scenes.md
  - Network cleaning: cleaning.md
  - Grids: grids.md
  - Flow discretization: flow_discretization.md
  - Fracture flow: fracture_flow.md
  - Mechanics discretization: mechanics_discretization.md
  - Contact mechanics: contact_mechanics.md
  - The model: model.md
  - Adding an effect: adding_an_effect.md
  - Initialization: initialization.md
  - Iterative solvers: iterative_solvers.md
  - "Iterative solvers: PETSc": iterative_solvers_petsc.md
  - "Heat (thermal effect)": thermal.md
  - "Heat: verification": thermal_verification.md
  - "Heat: Salt Cove": thermal_showcase.md
  - Salt Cove: salt_cove.md
  - Accuracy and cost: accuracy_cost.md
  - Error indicators: error_indicators.md
  - Robustness (hard cases): robustness.md
  - Iterative solvers: iterative_solvers.md
  - Uncertainty of the reference state: uncertainty.md
