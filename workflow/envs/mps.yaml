# Software of every rule (used with `snakemake --use-conda`; the default runs
# use the project venv, see README). The mps package is installed from this
# checkout.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - numpy>=1.26
  - numba>=0.59
  - scipy>=1.11
  - pandas>=2.0
  - xarray>=2023.6
  - netcdf4>=1.6
  - joblib>=1.3
  - matplotlib>=3.7
  - pip
  - pip:
      - --editable ../..
