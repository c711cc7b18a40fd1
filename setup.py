# Used by catkin_python_setup(); do not run directly.
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(packages=[
    'tradedctl', 'tradedctl.scene', 'tradedctl.sim', 'tradedctl.perception',
    'tradedctl.intent', 'tradedctl.planning', 'tradedctl.control', 'tradedctl.ros',
    'tradedctl.experiments'],
    package_dir={'': 'src'}))
