//! prophet's planning service over iceoryx2: fixed-size zero-copy message types, the server
//! loop and the client library.
