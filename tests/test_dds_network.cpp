// The DDS network settings (proto/dds_network.h): the generated Cyclone configuration carries every
// setting, bad values are refused naming the field, the command-line loader takes exactly the
// dds.* keys, Cyclone accepts what is generated (a participant comes up with non-default values),
// and a set CYCLONEDDS_URI replaces the generated configuration.
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include "proto/dds_network.h"
#include "proto/dds_transport.h"
#include "tests/test_support.h"

namespace poise::dds {
namespace {

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

TEST(DdsNetwork, DefaultsAreLoopbackAndSurviveARealNetwork) {
  const NetworkConfig c;
  ASSERT_TRUE(c.validate().ok());
  const std::string xml = cycloneXml(c);
  EXPECT_TRUE(contains(xml, "<NetworkInterface name=\"lo\"/>")) << xml;
  EXPECT_TRUE(contains(xml, "<AllowMulticast>false</AllowMulticast>")) << xml;
  EXPECT_TRUE(contains(xml, "<Peers><Peer Address=\"127.0.0.1\"/></Peers>")) << xml;
  EXPECT_TRUE(contains(xml, "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>")) << xml;
  EXPECT_TRUE(contains(xml, "<LeaseDuration>60s</LeaseDuration>")) << xml;
  EXPECT_TRUE(contains(xml, "<WhcHigh>8192KiB</WhcHigh>")) << xml;
}

TEST(DdsNetwork, InterfaceByAddressAndSeveralPeers) {
  NetworkConfig c;
  c.interface = "10.231.0.2";
  c.peers = " 10.231.0.1, 10.231.0.3 ,,replay-host ";
  ASSERT_TRUE(c.validate().ok()) << c.validate().message();
  EXPECT_EQ(peersOf(c), (std::vector<std::string>{"10.231.0.1", "10.231.0.3", "replay-host"}));
  const std::string xml = cycloneXml(c);
  EXPECT_TRUE(contains(xml, "<NetworkInterface address=\"10.231.0.2\"/>")) << xml;
  EXPECT_TRUE(contains(xml, "<Peer Address=\"10.231.0.1\"/><Peer Address=\"10.231.0.3\"/><Peer Address=\"replay-host\"/>")) << xml;
}

TEST(DdsNetwork, BadValuesNameTheField) {
  auto message = [](auto edit) {
    NetworkConfig c;
    edit(c);
    return c.validate().message();
  };
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.interface = "eth0\"/><x"; }), "dds.interface:"));
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.interface = ""; }), "dds.interface:"));
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.peers = "10.0.0.1,10.0.0.300"; }), "dds.peers: '10.0.0.300'"));
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.peers = "a\"b"; }), "dds.peers:"));
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.peers = " , "; }), "dds.peers: empty"));
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.lease_duration_s = 0.5; }), "dds.lease_duration_s:"));
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.whc_high_kib = 10; }), "dds.whc_high_kib:"));
  EXPECT_TRUE(contains(message([](NetworkConfig& c) { c.max_participant_index = 61; }), "dds.max_participant_index:"));
  NetworkConfig multicast_only;
  multicast_only.peers = "";
  multicast_only.multicast = true;
  EXPECT_TRUE(multicast_only.validate().ok());
  EXPECT_FALSE(contains(cycloneXml(multicast_only), "<Peers>"));
}

TEST(DdsNetwork, LoaderTakesTheDdsKeysAfterTheFile) {
  const std::string path = ::testing::TempDir() + "/poise_dds_" + std::to_string(::getpid()) + ".yaml";
  {
    std::ofstream f(path);
    f << "dds:\n  interface: veth1\n  peers: 10.231.0.1,10.231.0.2\n  lease_duration_s: 30\nenv:\n  state: guarded\n";
  }
  std::vector<std::string> sets = {"env.seed=3", "dds.lease_duration_s=90", "actor.envs=2"};
  NetworkConfig c;
  ASSERT_TRUE(loadNetworkConfig(path, &sets, &c).ok());
  EXPECT_EQ(c.interface, "veth1");
  EXPECT_EQ(c.peers, "10.231.0.1,10.231.0.2");
  EXPECT_EQ(c.lease_duration_s, 90.0);  // the --set after the file wins
  EXPECT_EQ(sets, (std::vector<std::string>{"env.seed=3", "actor.envs=2"}));
  std::vector<std::string> unknown = {"dds.lease=3"};
  const Status st = loadNetworkConfig("", &unknown, &c);
  EXPECT_FALSE(st.ok());
  EXPECT_TRUE(contains(st.message(), "dds.lease")) << st.message();
  std::vector<std::string> bad = {"dds.peers=not a host"};
  EXPECT_TRUE(contains(loadNetworkConfig("", &bad, &c).message(), "dds.peers:"));
  std::remove(path.c_str());
}

// Cyclone accepts the generated configuration with every setting changed (a wrong element name or
// unit would make dds_create_domain fail), on domains of this test's own.
TEST(DdsNetwork, CycloneAcceptsTheGeneratedConfiguration) {
  ::unsetenv("CYCLONEDDS_URI");
  NetworkConfig c;
  c.interface = "127.0.0.1";
  c.peers = "127.0.0.1,localhost";
  c.lease_duration_s = 75;
  c.whc_high_kib = 4096;
  c.max_participant_index = 40;
  auto p = Participant::create(215, c);  // no other test's domain (DDS integration 40..214, launcher 217..232)
  ASSERT_TRUE(p.ok()) << p.status().message();
  NetworkConfig bad;
  bad.lease_duration_s = 0;
  auto refused = Participant::create(0, bad);
  ASSERT_FALSE(refused.ok());
  EXPECT_TRUE(contains(refused.status().message(), "dds.lease_duration_s")) << refused.status().message();
}

// With CYCLONEDDS_URI set, Cyclone reads it and the generated configuration is not used: a URI that
// names an interface this host does not have makes the participant fail, whatever dds.* says.
TEST(DdsNetwork, CycloneddsUriReplacesTheGeneratedConfiguration) {
  const std::string path = ::testing::TempDir() + "/poise_uri_" + std::to_string(::getpid()) + ".xml";
  {
    std::ofstream f(path);
    f << "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"poise_no_such_if\"/></Interfaces>"
         "</General></Domain></CycloneDDS>";
  }
  ::setenv("CYCLONEDDS_URI", ("file://" + path).c_str(), 1);
  auto p = Participant::create(216);  // no other test's domain
  ::unsetenv("CYCLONEDDS_URI");
  EXPECT_FALSE(p.ok()) << "a participant came up on an interface that does not exist: CYCLONEDDS_URI was not read";
  std::remove(path.c_str());
}

}  // namespace
}  // namespace poise::dds
