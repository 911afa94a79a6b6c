Header header
TrackedPerson[] tracks
