"""Shim so that pip can install this offline without the wheel package (setup.py develop)."""

from setuptools import setup

setup()
