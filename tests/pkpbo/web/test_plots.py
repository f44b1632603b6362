from pkpbo.web.plots import Series, gg_plot, recommendations_plot, speed_plot

BOUNDS = [[-3.0] * 5, [1.0] * 5]


def test_the_recommendations_plot_draws_one_labelled_line_per_passenger():
    svg = recommendations_plot([("P001", [-1.0, -2.0, 0.5, -0.3, -2.9]), ("P002", [0.0] * 5)], BOUNDS).decode()
    assert svg.startswith("<?xml") and "<svg" in svg
    assert "P001" in svg and "P002" in svg  # text as text: the legend names them
    assert all(f"theta_{i}" in svg for i in range(1, 6))
    assert "no recommendation yet" not in svg


def test_the_recommendations_plot_says_so_without_a_recommendation():
    svg = recommendations_plot([], BOUNDS).decode()
    assert "no recommendation yet" in svg and "theta_1" not in svg


def test_the_ride_plots_still_say_no_ride_yet_without_a_ride():
    assert "no ride yet" in speed_plot([], "speed").decode()
    assert "no ride yet" in gg_plot([], "g-g").decode()
    profile = {"s_m": [0.0, 1.0], "v_kmh": [10.0, 20.0], "a_x_g": [0.1, 0.0], "a_y_g": [0.0, 0.2]}
    assert "ride a" in speed_plot([Series("ride a", profile, "C0")], "speed").decode()
