"""Print what the image installs before the source, one requirement a line: pyproject.toml's build
requirements (the source layer builds the package without network) and its dependencies.

    python3 docker/requirements.py [pyproject.toml]

Used by the Dockerfile's dependency layer and by docker/build-images.sh (the wheels for an offline build).
"""

import sys
import tomllib

with open(sys.argv[1] if len(sys.argv) > 1 else "pyproject.toml", "rb") as f:
    pyproject = tomllib.load(f)
print("\n".join(pyproject["build-system"]["requires"] + pyproject["project"]["dependencies"]))
