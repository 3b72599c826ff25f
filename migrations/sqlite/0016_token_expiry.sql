-- magcal store, version 16: tokens may expire. `expires_ns` is the instant (Unix ns, UTC)
-- from which the token is refused; NULL (every token created before this version, and the
-- bootstrap admin token) never expires.
ALTER TABLE tokens ADD COLUMN expires_ns INTEGER;
