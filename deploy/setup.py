"""colcon (ament_python) build of the deploy package. With pip, the package installs as part of
the lyapopt project instead (pyproject.toml at the repository root)."""

from glob import glob

from setuptools import setup

PACKAGE = "lyapopt_tb3"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="TurtleBot3 controller node for lyapopt",
    license="MIT",
    entry_points={
        "console_scripts": [
            "lyapopt-tb3 = lyapopt_tb3.node:main",
            "lyapopt-tb3-sim = lyapopt_tb3.sim:main",
            "lyapopt-tb3-excite = lyapopt_tb3.excite:main",
        ],
    },
)
