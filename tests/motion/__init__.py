"""Tests of artimo.motion (a package, so that test module names cannot clash with other folders)."""
