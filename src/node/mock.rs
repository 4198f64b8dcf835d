//! A scripted transport on a mock clock (unit tests of the loop's accounting).
