//! Latency figures as the benchmark reports them: percentiles in microseconds.

use ipc_types::latency::Percentiles;
use serde::Serialize;

/// p50, p90, p99, p99.9 and max of a set of latencies, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencyFigures {
    pub samples: usize,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

fn us(ns: u64) -> f64 {
    (ns as f64 / 100.0).round() / 10.0
}

impl From<Percentiles> for LatencyFigures {
    fn from(p: Percentiles) -> Self {
        LatencyFigures {
            samples: p.samples,
            p50_us: us(p.p50_ns),
            p90_us: us(p.p90_ns),
            p99_us: us(p.p99_ns),
            p999_us: us(p.p999_ns),
            max_us: us(p.max_ns),
        }
    }
}

impl LatencyFigures {
    /// The figures of `values` (ns); `None` if there are none.
    pub fn of(values: &mut [u64]) -> Option<Self> {
        Percentiles::of(values).map(Self::from)
    }

    /// The five figures in table order.
    pub fn row(&self) -> [f64; 5] {
        [self.p50_us, self.p90_us, self.p99_us, self.p999_us, self.max_us]
    }

    /// Each figure divided by the same figure of `floor`.
    pub fn ratio_to(&self, floor: &LatencyFigures) -> Ratios {
        let r = |a: f64, b: f64| {
            if b > 0.0 {
                (a / b * 100.0).round() / 100.0
            } else {
                f64::NAN
            }
        };
        Ratios {
            p50: r(self.p50_us, floor.p50_us),
            p90: r(self.p90_us, floor.p90_us),
            p99: r(self.p99_us, floor.p99_us),
            p999: r(self.p999_us, floor.p999_us),
            max: r(self.max_us, floor.max_us),
        }
    }
}

/// Figures as multiples of a floor's same figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ratios {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// A number for a table cell: one decimal, or `-` if missing.
pub fn cell(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.1}"),
        _ => "-".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_are_microseconds_and_ratios_divide_like_for_like() {
        let mut v: Vec<u64> = (1..=1000).map(|i| i * 1000).collect();
        let f = LatencyFigures::of(&mut v).unwrap();
        assert_eq!(f.row(), [500.0, 900.0, 990.0, 999.0, 1000.0]);
        let mut w: Vec<u64> = (1..=1000).map(|i| i * 500).collect();
        let floor = LatencyFigures::of(&mut w).unwrap();
        let r = f.ratio_to(&floor);
        assert_eq!([r.p50, r.p90, r.p99, r.p999, r.max], [2.0; 5]);
        assert_eq!(cell(Some(1.26)), "1.3");
        assert_eq!(cell(None), "-");
        assert!(LatencyFigures::of(&mut []).is_none());
    }
}
