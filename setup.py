"""The package layout: one import name, ``twin``, installed from three folders.

Everything else about the package is in pyproject.toml.  This file exists because
setuptools' own discovery (``[tool.setuptools.packages.find]``) names a package after its
folder, which would install ``controllers`` and ``models`` as top-level names.  Here every
package under each folder of :data:`LAYOUT` is found (a folder without ``__init__.py``
too, so a folder of data files ships) and named under the folder's import name.
"""

from setuptools import find_namespace_packages, setup

#: Import name -> the repository folder it is installed from.
LAYOUT = {"twin": "twin", "twin.controllers": "controllers", "twin.models": "models"}


def packages() -> list[str]:
    """Every package under the folders of :data:`LAYOUT`, by its import name."""
    found = []
    for name, folder in LAYOUT.items():
        subs = find_namespace_packages(folder, exclude=["__pycache__", "*.__pycache__"])
        found += [name, *(f"{name}.{sub}" for sub in subs)]
    return found


setup(packages=packages(), package_dir=LAYOUT)
