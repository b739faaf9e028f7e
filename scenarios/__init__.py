"""The shipped scenarios, installed as ``raptar_twin.scenarios`` so that
``raptar_twin.load_scenario("table4_8cm_20deg")`` and ``raptar-twin run table4_8cm_20deg`` find
them by name from any directory."""
