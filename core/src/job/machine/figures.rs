//! What the job says of itself: the figures its live state and its command are made of,
//! stated finite on the way out.

use super::Machine;
use crate::job::control::Commanded;
use crate::job::{JobState, Phase, SectionState, flow_kg_min};

impl Machine {
    /// The figures the live state and the command are made of, as computed: any may be
    /// non-finite here ([`Machine::state`] and [`Machine::commanded`] say 0 for those).
    fn figures(&self) -> Figures {
        let width = self.config.implement.working_width_m();
        let raw_distance_m = self.pass_raw_m();
        let distance_m = self.pass_distance_m();
        let speed_m_s = self.speed_m_s();
        let (open_area, open_amount) = (0..self.channels.len())
            .filter(|&ch| self.records(ch))
            .map(|ch| self.channels[ch].open_totals(distance_m, self.delayed(), self.unit))
            .fold((0.0, 0.0), |(area, amount), (a, b)| (area + a, amount + b));
        let area_ha = self.area_ha + open_area;
        let amount_kg = self.amount_kg + open_amount;
        let target = self.channels[0].ideal.target;
        let flow = flow_kg_min(self.unit.metric_rate(target), width, speed_m_s);
        let all_finite = [
            raw_distance_m,
            distance_m,
            speed_m_s,
            target,
            flow,
            area_ha,
            amount_kg,
        ]
        .iter()
        .all(|x| x.is_finite());
        Figures {
            raw_distance_m,
            distance_m,
            speed_m_s,
            target,
            flow,
            area_ha,
            amount_kg,
            in_pass: self.phase == Phase::Applying && all_finite,
        }
    }

    /// What the job commands now: the part of a command that says where and what to
    /// meter, for the whole implement and each section.
    pub(in crate::job) fn commanded(&self) -> Commanded {
        self.commanded_of(&self.figures())
    }

    fn commanded_of(&self, f: &Figures) -> Commanded {
        // A refused stay is the current cell but applies nothing.
        let whole = &self.channels[0];
        let cell = whole.open.map(|o| o.cell);
        let applying = f.in_pass && whole.open.is_some_and(|o| !o.refused);
        let sections = self.channels[1..]
            .iter()
            .map(|channel| {
                let applying = f.in_pass && channel.open.is_some_and(|o| !o.refused);
                let rate = channel.ideal.target;
                SectionState {
                    m: channel.open.map(|o| o.cell.m),
                    n: channel.open.map(|o| o.cell.n),
                    rate: if applying && rate.is_finite() {
                        rate
                    } else {
                        0.0
                    },
                    applying,
                }
            })
            .collect();
        Commanded {
            applying,
            m: cell.map(|c| c.m),
            n: cell.map(|c| c.n),
            rate: if applying { f.target } else { 0.0 },
            sections,
        }
    }

    /// The live state.
    ///
    /// Every number in it is finite: one that would not be is stated as 0, and the job as
    /// not applying (see the module documentation).
    pub(in crate::job) fn state(&self) -> JobState {
        let f = self.figures();
        let commanded = self.commanded_of(&f);
        let controller = (*self.controller != commanded).then(|| (*self.controller).clone());
        let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
        let delays = self.measured_delays_s();
        JobState {
            phase: self.phase,
            pass: self.pass,
            direction: self.direction,
            applying: commanded.applying,
            raw_distance_m: finite(f.raw_distance_m),
            distance_m: finite(f.distance_m),
            m: commanded.m,
            n: commanded.n,
            rate: commanded.rate,
            unit: self.config.prescription.unit().to_string(),
            speed_m_s: finite(f.speed_m_s),
            flow_kg_min: if commanded.applying { f.flow } else { 0.0 },
            area_ha: finite(f.area_ha),
            amount_kg: finite(f.amount_kg),
            measured_kg: self
                .measured_total_kg(f.distance_m)
                .filter(|x| x.is_finite()),
            measured_rate: self.channels[0]
                .meter
                .as_ref()
                .and_then(|w| w.rate)
                .filter(|x| x.is_finite() && commanded.applying),
            off_rates: self.off_rates[self
                .off_rates
                .len()
                .saturating_sub(crate::job::OFF_RATES_SHOWN)..]
                .to_vec(),
            measured_delay_changes: delays.len() as u64,
            measured_delay_s: crate::numeric::median(delays),
            anchors: self.anchors,
            coefficient: finite(self.coefficient_now()),
            slip_profile: self.profile.clone(),
            uncertainty_m: finite(self.uncertainty_m()),
            sections: commanded.sections,
            controller,
            commands_checked: 0,
            commands_diverged: 0,
            late_keys: Vec::new(),
            warnings: self.warnings.clone(),
        }
    }
}

/// See [`Machine::figures`].
struct Figures {
    raw_distance_m: f64,
    distance_m: f64,
    speed_m_s: f64,
    target: f64,
    flow: f64,
    area_ha: f64,
    amount_kg: f64,
    /// In a pass, applying, with every figure finite.
    in_pass: bool,
}
