//! Convergence of the flow samplers on a field with a known exact solution.
//!
//! Data N(mu, sigma^2) per coordinate and noise N(0, 1): the exact
//! probability-flow velocity is `v = m' + (s'/s)(x - m)` with
//! `m(t) = (1 - t) mu`, `s(t)^2 = (1 - t)^2 sigma^2 + t^2`, and the exact flow
//! from t = 1 maps the noise `z` to `mu + sigma z`. Prints the largest error
//! at t = 0 against the number of steps as a markdown table.
//!
//! Run: `cargo run -p nexus-core --example flow_convergence`

use nexus_core::flow::{sample_flow, FlowOptions, Sampler, VelocityField};
use nexus_core::Rng;

const MU: f64 = 0.7;
const SIGMA: f64 = 0.2;
const COORDINATES: usize = 4096;
const STEPS: [usize; 6] = [1, 2, 4, 8, 16, 32];

struct Gaussian;

impl VelocityField for Gaussian {
    type Error = core::convert::Infallible;

    fn velocity(&mut self, x: &[f32], t: f32, out: &mut [f32]) -> Result<(), Self::Error> {
        let t = t as f64;
        let s2 = SIGMA * SIGMA;
        let m = (1.0 - t) * MU;
        let k = (t - (1.0 - t) * s2) / ((1.0 - t) * (1.0 - t) * s2 + t * t);
        for (o, &xi) in out.iter_mut().zip(x) {
            *o = (-MU + k * (xi as f64 - m)) as f32;
        }
        Ok(())
    }
}

fn main() {
    let mut noise = vec![0.0f32; COORDINATES];
    Rng::new(0).fill_normal(&mut noise);
    let samplers = [Sampler::Euler, Sampler::Heun, Sampler::DpmSolver2];
    println!(
        "Max |x(0) - (mu + sigma z)| over {COORDINATES} coordinates, mu = {MU}, sigma = {SIGMA}; \
         (n) = velocity evaluations.\n"
    );
    println!("| steps | Euler | Heun | DpmSolver2 |");
    println!("|------:|------:|-----:|-----------:|");
    for steps in STEPS {
        let cells: Vec<String> = samplers
            .iter()
            .map(|&sampler| {
                let mut x = noise.clone();
                let opts = FlowOptions { steps, sampler };
                match sample_flow(&mut Gaussian, &mut x, &opts) {
                    Ok(()) => {
                        let err = x
                            .iter()
                            .zip(&noise)
                            .map(|(&xi, &z)| (xi as f64 - (MU + SIGMA * z as f64)).abs())
                            .fold(0.0, f64::max);
                        format!("{err:.3e} ({})", sampler.evaluations(steps))
                    }
                    Err(e) => format!("error: {e:?}"),
                }
            })
            .collect();
        println!("| {steps} | {} |", cells.join(" | "));
    }
}
