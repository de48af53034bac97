//! The paper's published figures (Table II, Sec. V-B), copied here so the
//! comparison tables never depend on anything outside the repository.

/// One row of the paper's Table II: method, success rate (%), mean search time of
/// the successful tests (s), over 1000 tests.
pub struct PaperRow {
    /// Our planner name for the same method.
    pub planner: &'static str,
    pub method: &'static str,
    pub success_pct: f64,
    /// "Success Rate Decrease (%)" as printed (for the dense rows it is not
    /// 97.0 − rate: the paper prints −2.92 and −3.09 where 97.0 − rate gives −3.00
    /// and −2.92; we show the printed figures).
    pub success_decrease: Option<f64>,
    pub mean_time_s: f64,
    /// "Ave. Search Time Increment (%)" as printed.
    pub time_increment: Option<f64>,
}

/// Table II, "Comparison experimental results". The reference row is "Our Method".
pub const TABLE_II: [PaperRow; 5] = [
    PaperRow {
        planner: "rl",
        method: "Our Method",
        success_pct: 97.0,
        success_decrease: None,
        mean_time_s: 113.72,
        time_increment: None,
    },
    PaperRow {
        planner: "parallel",
        method: "Parallel",
        success_pct: 78.37,
        success_decrease: Some(18.63),
        mean_time_s: 1505.26,
        time_increment: Some(1223.65),
    },
    PaperRow {
        planner: "dense-parallel",
        method: "Dense Parallel",
        success_pct: 100.0,
        success_decrease: Some(-2.92),
        mean_time_s: 2580.30,
        time_increment: Some(2168.99),
    },
    PaperRow {
        planner: "extended-square",
        method: "Extended Square",
        success_pct: 77.45,
        success_decrease: Some(19.55),
        mean_time_s: 1643.93,
        time_increment: Some(1345.6),
    },
    PaperRow {
        planner: "dense-extended-square",
        method: "Dense Extended Square",
        success_pct: 99.92,
        success_decrease: Some(-3.09),
        mean_time_s: 3004.74,
        time_increment: Some(2542.23),
    },
];

/// The paper's row for a planner, if it published one.
pub fn row(planner: &str) -> Option<&'static PaperRow> {
    TABLE_II.iter().find(|r| r.planner == planner)
}
