//! What every layer uses: typed errors ([`error`]), files written atomically ([`io`]), progress bars
//! ([`progress`]) and Gauss–Legendre quadrature ([`quadrature`]).

pub mod error;
pub mod io;
pub mod progress;
pub mod quadrature;
