import ecaaf


def test_version_is_set() -> None:
    assert ecaaf.__version__
