"""The whole conftest of a package that tests against ar601m_grasp: enable its test kit."""

pytest_plugins = ['ar601m_grasp.testing.pytest_plugin']
