# Cross-cutting tests. C++ unit tests live beside their code (foo_test.cc); the end-to-end suite
# (a real cadp-server driven by the Python client, cadpctl and buf curl, the README's commands and
# the container files) is tests/python, run by scripts/test with /usr/bin/python3 -m pytest.
